"""User accounts and sign-in tokens."""
