"""State estimation: contacts, joint derivatives, base orientation, Kalman filter + RTS smoother."""
