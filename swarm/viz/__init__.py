"""The Rerun bridge (`swarm viz`): the only package that imports rerun (docs/conventions.md)."""
