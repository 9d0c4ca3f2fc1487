"""CNN features: the store (``store``), backbones and extraction, import of released features."""

from .store import FeatureStore, FeatureWriter, list_feature_sets, open_features, resolve_feature_set

__all__ = ["FeatureStore", "FeatureWriter", "open_features", "list_feature_sets", "resolve_feature_set"]
