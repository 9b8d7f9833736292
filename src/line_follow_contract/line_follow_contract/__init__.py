"""The contract between the workspace's nodes, in code (see docs/ARCHITECTURE.md)."""
