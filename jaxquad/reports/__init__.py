"""Every matplotlib and markdown writer: sweep reports, paper and helix figures, stability maps."""
