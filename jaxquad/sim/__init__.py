"""The closed loop: settings, the step and the rollout, online indices, failure reasons, batching."""
