"""Joint-constrained refinement: the learned model's rotational and prismatic joints
re-estimated from the markers' image corners over all frames.

``joints`` writes each family as a parameter vector around the learner's model;
``problem`` fits one link (joint, latent values, parent poses) to the corners; ``model``
does it for every link of a model and keeps the refined joints that explain the corners.
"""

from vision_artic.refine.model import ModelRefinement, link_observations, refine_model
from vision_artic.refine.problem import LinkObservations, LinkRefinement, refine_link

__all__ = ["LinkObservations", "LinkRefinement", "ModelRefinement", "link_observations",
           "refine_link", "refine_model"]
