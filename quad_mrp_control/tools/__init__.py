"""Tools beside the nodes: the process orchestrator (quad_mrp_launch), bag recording, analysis."""
