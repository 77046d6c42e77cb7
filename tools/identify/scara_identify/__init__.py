"""scara_identify: identification of the arm's base parameters, friction and motor constants
from drive logs (IDIM-WLS, Gautier & Khalil), exciting motions, and simulated drive logs.
See tools/identify/README.md."""
