"""The synthetic human demonstrator: hand model, settings, textures, rendering."""
