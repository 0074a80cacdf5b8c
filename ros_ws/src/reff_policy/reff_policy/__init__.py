"""reff_policy: see the package README section in the repository's README.md."""
