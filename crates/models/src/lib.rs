//! Inference-only models for robodiag: the model bundle, scaler and PCA, the deep belief network, random
//! forest and extra-trees inference from scikit-learn's flat arrays, and confidence-weighted voting.
