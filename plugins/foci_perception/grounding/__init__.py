"""Groundings that read the camera alone (`model-search`): modules one step each, `self_filter`
(the robot by its model), `table`, `clusters`, `search` (size, colour and shape cues) and
`model_search`, the part that runs them. Importing the package imports none of them."""
