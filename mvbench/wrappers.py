"""``mvbench.wrappers``: observations SB3 and other libraries take (the code: :mod:`mvbench.evaluation.wrappers`).

    from mvbench.wrappers import FlattenViews, FrozenFeatures, FrozenFeaturesVector
"""

from mvbench.evaluation.wrappers import FlattenViews, FrozenFeatures, FrozenFeaturesVector

__all__ = ["FlattenViews", "FrozenFeatures", "FrozenFeaturesVector"]
