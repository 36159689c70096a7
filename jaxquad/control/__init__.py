"""Controllers: the super-twisting laws (paper and equivalent) and their sliding variables."""
