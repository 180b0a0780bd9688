//! The fleet broker: teacher registry and dataset store (fleet issue).
