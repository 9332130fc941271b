"""Compose the Hydra config for a command (Compose API; Typer owns the command line).

``conf/`` is ``$RMP_CONFIG_DIR``, else the one next to the package (source checkout, editable install), else ``./conf``.
"""

from __future__ import annotations

from typing import Any

from rmpcli.errors import ConfigError
from rmpcli.inputs import config_dir

#: config keys whose contents the YAML files declare (not the schema): trees, scene objects, articulations
_FREE_FORM = ("tree.", "task.scene.", "task.articulated.")


def _one_line(exc: Exception) -> str:
    """Hydra/OmegaConf errors span several lines: keep the informative ones on one line."""
    skip = ("full_key:", "object_type=", "reference_type=", "Set the environment variable",
            "To append to your config", "Config search path", "provider=")
    text = str(exc).strip()
    cause = exc.__cause__
    if cause is not None and text.startswith("Error merging override"):  # the reason is in the cause
        text = str(cause).strip()
    lines = [ln.strip() for ln in text.splitlines()]
    key = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("full_key:")), None)
    kept = [ln for ln in lines if ln and not ln.startswith(skip)]
    text = "; ".join(kept) or type(exc).__name__
    if text.startswith("Could not override"):
        name = text.split("'")[1] if text.count("'") >= 2 else ""
        hint = ""
        if name.startswith(_FREE_FORM):  # mappings the YAML fills: a field it does not set is added with +
            hint = f"; a field the YAML does not set is added with a leading +: +{name}=..."
        close = _did_you_mean(name)
        text = text.replace("Could not override", "unknown key").rstrip(".") + (
            f" (did you mean {close}?{hint})" if close else f" (check its spelling{hint})")
    text = text.replace("Available options:;", "available options:").replace(":;", ":")
    if key and key not in text:
        text += f" (key: {key})"
    return text[:400]


def _did_you_mean(name: str) -> str | None:
    """The schema key closest to a misspelt dotted key, segment by segment (``potental.sigma`` ->
    ``potential.sigma``), or None when no segment is close to a real one."""
    import difflib
    import typing
    from dataclasses import fields, is_dataclass

    from rmpcli.config.schema import RootCfg

    node: Any = RootCfg
    out = []
    for part in name.split("."):
        if not is_dataclass(node):
            return None
        hints = typing.get_type_hints(node)
        names = [f.name for f in fields(node)]
        if part not in names:
            m = difflib.get_close_matches(part, names, n=1, cutoff=0.6)
            if not m:
                return None
            part = m[0]
        out.append(part)
        node = hints.get(part)
    close = ".".join(out)
    return close if close != name else None


SCHEMA_NAME = "rmp_schema"


def register_schema() -> None:
    """Register ``RootCfg`` with Hydra's ConfigStore as ``rmp_schema``, the first entry of
    ``config.yaml``'s defaults: every key and its default come from the dataclasses (the one place),
    so the YAML files hold only what differs, and ``key=value`` works for every key of the schema."""
    from hydra.core.config_store import ConfigStore

    from rmpcli.config.schema import RootCfg

    ConfigStore.instance().store(name=SCHEMA_NAME, node=RootCfg)


def compose(overrides: list[str] | None = None) -> Any:
    """Compose ``config.yaml`` with ``overrides`` (``key=value``), type-check and validate it.

    Returns a read-only, resolved OmegaConf config with the schema of ``RootCfg``.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from rmpcli.config.rules import validate
    from rmpcli.config.schema import RootCfg

    register_schema()
    overrides = list(overrides or [])
    for ov in overrides:
        if "=" not in ov and not ov.startswith("~"):
            raise ConfigError(f"override {ov!r} is not key=value (e.g. task.shape=Angle) or ~key (delete a key)")
    deleted, overrides = split_deletions(overrides)  # `~key`: reset to the schema default (reset_deleted)
    try:
        with initialize_config_dir(config_dir=str(config_dir()), version_base=None):
            raw = hydra_compose(config_name="config", overrides=overrides, return_hydra_config=True)
            variant = _variant(overrides, raw, lambda ov: hydra_compose(
                config_name="config", overrides=ov, return_hydra_config=True))
        OmegaConf.set_struct(raw, False)
        del raw["hydra"]
        OmegaConf.set_struct(raw, True)
        reset_deleted(raw, deleted)
        raw.variant = raw.get("variant") or variant  # variant=NAME on the command line wins
        if raw.variant and not any(override_key(ov) == "run_dir" for ov in overrides):  # a chosen folder is kept
            raw.run_dir = f"{raw.run_dir}/{raw.variant}"
        OmegaConf.resolve(raw)
        cfg = OmegaConf.merge(OmegaConf.structured(RootCfg), raw)
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(f"bad configuration: {_one_line(exc)}") from None
    validate(cfg)
    OmegaConf.set_readonly(cfg, True)
    _threads(cfg)
    return cfg


#: config groups whose choice makes a run a variant of its task: a variant gets its own run folder
#: ``outputs/<task>/<group>-<choice>[+...]`` so that it never collides with (or overwrites) the task's
#: nominal run. ``task`` itself names the folder; ``robot`` follows the task.
VARIANT_GROUPS = ("scenario", "tree", "metric", "potential", "fine_tune", "profile")


def override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~").removeprefix("override ").strip()


def _variant(overrides: list[str], raw: Any, compose_with: Any) -> str:
    """The variant name of a run: every group of :data:`VARIANT_GROUPS` chosen on the command line
    with a choice other than the task's own default, as ``group-choice`` joined by ``+`` in that
    order (``scenario-door_moved``, ``tree-drawer_gripper+profile-smoke``); "" for the task's
    nominal run. The defaults come from composing the same command line without those groups."""
    chosen = [g for g in VARIANT_GROUPS if any(override_key(ov) == g for ov in overrides)]
    if not chosen:
        return ""
    # the default choices need only the other group choices (task=..., robot=...) and where to find them
    # (hydra.searchpath: --config-dir): a value override such as tree.obstacles.pole.radius=0.05 may name
    # a key that only the chosen group's config has
    base = compose_with([ov for ov in overrides if override_key(ov) not in VARIANT_GROUPS
                         and ("." not in override_key(ov) or override_key(ov).startswith("hydra."))])
    now, was = raw.hydra.runtime.choices, base.hydra.runtime.choices

    def choice(g: str) -> str:  # a list of configs (scenario=[door_moved,dynamics]) has no single choice
        if now.get(g) is not None:
            return str(now.get(g))
        value = next(ov.split("=", 1)[1] for ov in overrides if override_key(ov) == g)
        return ",".join(v.strip() for v in value.strip("[]").split(","))

    return "+".join(f"{g}-{choice(g)}" for g in chosen if now.get(g) is None or now.get(g) != was.get(g))


#: a multirun's ``~key`` overrides travel to its jobs as this list (Hydra cannot sweep a deletion)
DELETED_KEY = "rmp_deleted"


def quoted(value: object) -> str:
    """``value`` as a quoted Hydra override value: a folder with spaces, parentheses, commas, brackets or
    ``=`` (``outputs/run (v2)``) would otherwise be read as override grammar."""
    return "'" + str(value).replace("'", "\\'") + "'"


def split_deletions(overrides: list[str]) -> tuple[list[str], list[str]]:
    """(keys of the ``~key`` overrides, the other overrides)."""
    deleted = [ov[1:].strip() for ov in overrides if ov.startswith("~") and "=" not in ov]
    return deleted, [ov for ov in overrides if not (ov.startswith("~") and "=" not in ov)]


#: :func:`deletion_defaults`' value for a key inside a free-form section (``tree``, ``task.scene``, ...):
#: the key is removed, not reset
DELETE = "<delete>"


def deletion_defaults(deleted: list[str]) -> dict[str, Any]:
    """{key: its schema default, or :data:`DELETE` for a key inside a section the schema leaves free-form
    (``tree``, ``task.scene``: their content is the YAML's)}; ConfigError for a key the schema lacks."""
    from omegaconf import DictConfig, OmegaConf

    from rmpcli.config.schema import RootCfg

    defaults = OmegaConf.structured(RootCfg)
    absent = "<absent>"
    out: dict[str, Any] = {}
    for key in deleted:
        value = OmegaConf.select(defaults, key, default=absent)
        if not (isinstance(value, str) and value == absent):
            out[key] = value
            continue
        head = key.rsplit(".", 1)[0] if "." in key else ""
        parent = OmegaConf.select(defaults, head, default=absent) if head else absent
        while isinstance(parent, str) and "." in head:  # the nearest section the schema has
            head = head.rsplit(".", 1)[0]
            parent = OmegaConf.select(defaults, head, default=absent)
        if not (isinstance(parent, DictConfig) and OmegaConf.get_type(parent) is dict):
            raise ConfigError(f"~{key}: no such key to delete (check its spelling)")
        out[key] = DELETE
    return out


def reset_deleted(raw: Any, deleted: list[str]) -> None:
    """``~key``: with the schema as the base, Hydra cannot delete a schema field, so each key is set back
    to its schema default (what deleting it meant before the schema), replacing a dict rather than
    merging into it; a key inside a free-form section (``~tree.leaves.avoid_cabinet``) is removed.
    ConfigError for a key the schema does not have, or a free-form key this config does not hold."""
    from omegaconf import OmegaConf, open_dict

    for key, default in deletion_defaults(deleted).items():
        if isinstance(default, str) and default == DELETE:
            head, leaf = key.rsplit(".", 1)
            parent = OmegaConf.select(raw, head, default=None)
            if not (OmegaConf.is_dict(parent) and leaf in parent):
                raise ConfigError(f"~{key}: no such key to delete (check its spelling)")
            with open_dict(parent):
                del parent[leaf]
        else:
            OmegaConf.update(raw, key, default, merge=False)


def _threads(cfg: Any) -> None:
    from rmpcli.threads import apply

    apply(int(cfg.threads))


def typed(raw: Any, run_dir: str | None = None, variant: str | None = None) -> Any:
    """A composed (raw) config -> the validated, read-only ``RootCfg`` config (as :func:`compose`
    returns), optionally with ``run_dir`` and ``variant`` replaced. Used for configs Hydra composed
    itself (multiruns)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from rmpcli.config.rules import validate
    from rmpcli.config.schema import RootCfg

    try:
        raw = OmegaConf.create(OmegaConf.to_container(raw, resolve=True))
        reset_deleted(raw, list(raw.pop(DELETED_KEY, None) or []))
        if run_dir is not None:
            raw.run_dir = run_dir
        if variant is not None and not raw.get("variant"):
            raw.variant = variant
        cfg = OmegaConf.merge(OmegaConf.structured(RootCfg), raw)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"bad configuration: {_one_line(exc)}") from None
    validate(cfg)
    OmegaConf.set_readonly(cfg, True)
    _threads(cfg)
    return cfg


def to_yaml(cfg: Any) -> str:
    from omegaconf import OmegaConf

    return OmegaConf.to_yaml(cfg, resolve=True)


