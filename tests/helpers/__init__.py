"""Test helpers shared by the test modules (importable as ``helpers``: pyproject sets pytest's pythonpath to tests/)."""
