site_name: notc-pin
site_description: Pinocchio-backed trajectory-tracking control research with geared DC motors and the Neural Online Torque Compensator
docs_dir: docs
strict: true
exclude_docs: |
  api_pages.py
  hooks.py
hooks:
  - docs/hooks.py

theme:
  name: material
  font: false  # no web fonts: nothing is fetched at build or view time
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false  # parameters are named with their unit: 'kp [V/rad]'
              warn_missing_types: false
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Using it:
    - Usage: usage.md
    - Scenarios and TOML files: scenarios.md
    - Results format and reliability: results.md
    - Metrics: metrics.md
    - The 3D viewer: viewer.md
  - The paper:
    - The reproduction: reproduction.md
    - The paper and its reconstruction: reconstruction.md
  - Robots and controllers:
    - n-DOF arms: ndof.md
    - The one set-up: setup.md
    - Baselines and the comparison harness: baselines.md
    - Learning controllers and the Gym environment: learning.md
    - Drive and sensing: drive-and-sensing.md
    - Mechanics: mechanics.md
  - Runs at scale:
    - Sweeps: sweeps.md
    - Batched runs: batch.md
    - Speed and bench: bench.md
  - Developing:
    - Architecture: architecture.md
    - Extending: extending.md
    - Tests and mutation testing: testing.md
    - Adding a plant backend: extending-plant.md
  # api-pages: begin (docs/api_pages.py)
  - API reference:
    - api/index.md
    - notc_pin: api/notc_pin.md
    - notc_pin.analysis: api/notc_pin.analysis.md
    - notc_pin.analysis.learning: api/notc_pin.analysis.learning.md
    - notc_pin.analysis.metrics: api/notc_pin.analysis.metrics.md
    - notc_pin.analysis.paper: api/notc_pin.analysis.paper.md
    - notc_pin.analysis.plots: api/notc_pin.analysis.plots.md
    - notc_pin.apps: api/notc_pin.apps.md
    - notc_pin.apps.bench: api/notc_pin.apps.bench.md
    - notc_pin.apps.cli: api/notc_pin.apps.cli.md
    - notc_pin.apps.compare: api/notc_pin.apps.compare.md
    - notc_pin.apps.engines: api/notc_pin.apps.engines.md
    - notc_pin.apps.ndof: api/notc_pin.apps.ndof.md
    - notc_pin.apps.reproduce: api/notc_pin.apps.reproduce.md
    - notc_pin.apps.resume_log: api/notc_pin.apps.resume_log.md
    - notc_pin.apps.runner: api/notc_pin.apps.runner.md
    - notc_pin.apps.sweep: api/notc_pin.apps.sweep.md
    - notc_pin.control: api/notc_pin.control.md
    - notc_pin.control.base: api/notc_pin.control.base.md
    - notc_pin.control.baselines: api/notc_pin.control.baselines.md
    - notc_pin.control.design: api/notc_pin.control.design.md
    - notc_pin.control.network: api/notc_pin.control.network.md
    - notc_pin.control.nn_lewis: api/notc_pin.control.nn_lewis.md
    - notc_pin.control.notc: api/notc_pin.control.notc.md
    - notc_pin.control.notc_id: api/notc_pin.control.notc_id.md
    - notc_pin.control.paper_law: api/notc_pin.control.paper_law.md
    - notc_pin.control.registry: api/notc_pin.control.registry.md
    - notc_pin.errors: api/notc_pin.errors.md
    - notc_pin.gym: api/notc_pin.gym.md
    - notc_pin.gym.env: api/notc_pin.gym.env.md
    - notc_pin.models: api/notc_pin.models.md
    - notc_pin.models.catalogue: api/notc_pin.models.catalogue.md
    - notc_pin.models.gears: api/notc_pin.models.gears.md
    - notc_pin.models.motor_catalogue: api/notc_pin.models.motor_catalogue.md
    - notc_pin.models.motors: api/notc_pin.models.motors.md
    - notc_pin.models.payload: api/notc_pin.models.payload.md
    - notc_pin.models.perturbation: api/notc_pin.models.perturbation.md
    - notc_pin.models.sizing: api/notc_pin.models.sizing.md
    - notc_pin.models.trajectories: api/notc_pin.models.trajectories.md
    - notc_pin.models.urdf: api/notc_pin.models.urdf.md
    - notc_pin.models.visual: api/notc_pin.models.visual.md
    - notc_pin.scenarios: api/notc_pin.scenarios.md
    - notc_pin.scenarios.catalogue: api/notc_pin.scenarios.catalogue.md
    - notc_pin.scenarios.config: api/notc_pin.scenarios.config.md
    - notc_pin.scenarios.options: api/notc_pin.scenarios.options.md
    - notc_pin.scenarios.overrides: api/notc_pin.scenarios.overrides.md
    - notc_pin.scenarios.plugins: api/notc_pin.scenarios.plugins.md
    - notc_pin.scenarios.realism: api/notc_pin.scenarios.realism.md
    - notc_pin.scenarios.resolve: api/notc_pin.scenarios.resolve.md
    - notc_pin.scenarios.scenario: api/notc_pin.scenarios.scenario.md
    - notc_pin.scenarios.setups: api/notc_pin.scenarios.setups.md
    - notc_pin.scenarios.setups.check: api/notc_pin.scenarios.setups.check.md
    - notc_pin.scenarios.setups.paper: api/notc_pin.scenarios.setups.paper.md
    - notc_pin.scenarios.setups.presets: api/notc_pin.scenarios.setups.presets.md
    - notc_pin.scenarios.setups.registry: api/notc_pin.scenarios.setups.registry.md
    - notc_pin.scenarios.setups.robot: api/notc_pin.scenarios.setups.robot.md
    - notc_pin.scenarios.setups.urdf: api/notc_pin.scenarios.setups.urdf.md
    - notc_pin.scenarios.spec: api/notc_pin.scenarios.spec.md
    - notc_pin.scenarios.windows: api/notc_pin.scenarios.windows.md
    - notc_pin.sim: api/notc_pin.sim.md
    - notc_pin.sim.budget: api/notc_pin.sim.budget.md
    - notc_pin.sim.disturbances: api/notc_pin.sim.disturbances.md
    - notc_pin.sim.drive: api/notc_pin.sim.drive.md
    - notc_pin.sim.friction: api/notc_pin.sim.friction.md
    - notc_pin.sim.linearize: api/notc_pin.sim.linearize.md
    - notc_pin.sim.locks: api/notc_pin.sim.locks.md
    - notc_pin.sim.loop: api/notc_pin.sim.loop.md
    - notc_pin.sim.plant: api/notc_pin.sim.plant.md
    - notc_pin.sim.protocols: api/notc_pin.sim.protocols.md
    - notc_pin.sim.results: api/notc_pin.sim.results.md
    - notc_pin.sim.sensors: api/notc_pin.sim.sensors.md
    - notc_pin.sim.steppers: api/notc_pin.sim.steppers.md
    - notc_pin.viewer: api/notc_pin.viewer.md
    - notc_pin.viewer.assets: api/notc_pin.viewer.assets.md
    - notc_pin.viewer.command: api/notc_pin.viewer.command.md
    - notc_pin.viewer.frames: api/notc_pin.viewer.frames.md
    - notc_pin.viewer.html: api/notc_pin.viewer.html.md
    - notc_pin.viewer.live: api/notc_pin.viewer.live.md
    - notc_pin.viewer.robot: api/notc_pin.viewer.robot.md
    - notc_pin.viewer.scene: api/notc_pin.viewer.scene.md
  # api-pages: end
