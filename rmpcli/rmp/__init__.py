"""RMP algebra and leaf policies in torch (batched: every state is (B, n))."""
