"""The world the controller flies in: plant, payload, faults, disturbance, reference."""
