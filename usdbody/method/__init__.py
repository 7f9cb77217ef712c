"""The paper's method in pure numpy, in pipeline order: skinning, joint regressor, body vectors, PCA,
measurements, calibration, regression, the model and the modifier."""
