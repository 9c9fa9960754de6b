"""The model registry: numbered versions per marker set and the aliases that point at them."""
