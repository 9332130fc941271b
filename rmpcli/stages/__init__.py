"""Stage orchestration: read inputs -> call the algorithm -> write the artifact + provenance.

The only package that touches both :mod:`rmpcli.io` and the algorithm modules.
"""
