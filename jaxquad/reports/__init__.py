"""Every matplotlib and markdown writer: sweep and tuning reports, paper and helix figures,
stability maps."""
