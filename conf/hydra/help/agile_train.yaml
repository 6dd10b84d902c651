# `python -m harness.train --help`: Hydra's help template for BGS training (conf/train.yaml).
# ${public_config_groups:} (harness/cli_help.py) is Hydra's $APP_CONFIG_GROUPS without the
# private _schema/... groups the plugins register their schemas in.
app_name: harness.train

header: |
  ${hydra.help.app_name}: train a learned catching policy (BGS) on the simulated world.

  Usage:
    python -m harness.train controller=bgs backend=sim thrower=mechanical [KEY=VALUE ...]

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
