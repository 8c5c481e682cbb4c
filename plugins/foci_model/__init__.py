"""The interaction model: point-cloud and text encoders, fusion, and goal heads (torch)."""
