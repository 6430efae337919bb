"""The batched pursuit-evasion world: the environment (env), the camera and Kalman filter
(sensing), the networks' input features (features) and the fixed-IC episode runner
(episodes)."""
