"""Scoring meshes against prompts: run folders and other tools' mesh files, rendered alike, and method comparisons."""
