"""``rmp deploy``: a compiled policy on a Franka (FR3) through libfranka at 1 kHz (``docs/deploy.md``)."""
