"""A trained student on one robot: the controller (detections in, commands out; its own
Kalman filter and LSTM state), its export to ONNX / TorchScript, a runtime that needs only
numpy and onnxruntime, and the offline replay of a robot's detection log."""
