"""The second model, the Carlson-Langer chain: its references, readings and speed."""
