"""The pipeline's stages: one module per stage, the stage table and the runner.
"""
