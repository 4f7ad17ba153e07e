"""The learning stage: link models, their selection per pair, the kinematic structure."""
