# `python -m harness.tune --help`: Hydra's help template for the tuner (conf/tune.yaml).
# ${public_config_groups:} (harness/cli_help.py) is Hydra's $APP_CONFIG_GROUPS without the
# private _schema/... groups the plugins register their schemas in.
app_name: harness.tune

header: |
  ${hydra.help.app_name}: blackbox tuning of a controller's parameters (docs/tuning.md).

  Usage:
    python -m harness.tune tune=sqp_cma [KEY=VALUE ...]

  Re-running the same command resumes from the run dir's state.npz.

footer: |
  Hydra's own flags: --hydra-help. Print the composed config: --cfg job [overrides].

template: |
  ${hydra.help.header}
  == Configuration groups ==
  Compose your configuration from those groups (group=option)

  ${public_config_groups:}

  == Config ==
  Override anything in the config (foo.bar=value)

  $CONFIG

  ${hydra.help.footer}
