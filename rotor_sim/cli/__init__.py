"""Command-line tools (placeholder, to be replaced)."""
