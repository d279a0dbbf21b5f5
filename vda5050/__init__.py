"""VDA 5050 2.1.0 for antfleet: message models and the pure mappings of the bridge."""
