"""``rocksight config``: print the resolved configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app


@app.command("config")
def config_command(
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
) -> None:
    """Print the resolved configuration as TOML (defaults overlaid with --config).

    Example: rocksight config > my.toml
    """
    from rocksight.config import load_config, to_toml

    typer.echo(to_toml(load_config(config)), nl=False)
