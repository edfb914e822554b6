site_name: bo-ddp-gym
site_description: Gymnasium environments with the step duration in the action, the BO-DDP planner, and RL baselines
docs_dir: docs
theme:
  name: material
nav:
  - Home: index.md
  - Models and the Taylor flow: models.md
  - The BO-DDP solver: solver.md
  - The solver on unseen systems: generality.md
  - Environments: environments.md
  - The planner as a policy: policy.md
  - Real-time MPC: mpc.md
  - Obstacles: obstacles.md
  - RL baselines: rl.md
  - RL against BO-DDP: comparison.md
  - The sweep's budget raises: raises.md
  - DAgger, the studies: dagger.md
  - RL notes: rl_notes.md
  - Reproducing the paper: reproduce.md
  - Bring your own system: byo_model.md
  - Status and lab notes: status.md
markdown_extensions:
  - tables
  - md_in_html
validation:
  links:
    # ../README.md and ../results/*.json are files of the repository, not pages of the site
    not_found: info
    unrecognized_links: info
