"""Software-in-the-loop harness of the CAN gateway."""
