"""Recipes: the YAML files as written (`recipe_files`) and the typed, resolved recipe (`recipe`)."""
