"""The end-to-end demo (``hltp demo``): its options, its pipeline and its deployment steps."""
