"""What jaxquad writes from a spec: one run_* per study, each driving its study folder (prepare, compute by the study or engine, commit, the staged report, finish)."""
