"""The Rerun bridge (`swarm viz`): the only package that imports rerun (STYLE rule 2)."""
