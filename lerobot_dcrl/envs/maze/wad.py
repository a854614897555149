"""Build the 60 mazes into one Doom WAD (maps MAP01..MAP60) with omgifol, cached on disk.

Each map is one square sector of 800 x 800 map units (walls on its boundary) with the maze's interior walls
as impassable two-sided lines, and a player start (the env moves the player at every reset). VizDoom builds
the BSP nodes itself when it loads a map without them. The WAD is not committed: it is built on first use
into ``$DCRL_CACHE_DIR`` (default ``~/.cache/lerobot_dcrl``), named after a hash of the layouts and of this
builder, so a changed layout or builder never reuses a stale file.

VizDoom's engine writes its config (``_vizdoom.ini``) where it is told, but when it generates a fresh one it
points the search and autoexec paths at ``./_vizdoom`` and creates that folder in the current directory.
``doom_config`` therefore seeds a config whose paths point elsewhere, so nothing is ever created in the user's
working directory. Each engine gets its own config in a private temporary folder: the engine rewrites its
config (not atomically) when it closes, and an engine starting beside one that is rewriting a shared file reads
it half-written, generates a fresh one and creates ``./_vizdoom`` (measured: 6 processes opening and closing
games on one shared config left ``./_vizdoom`` within 34 s).
"""

import hashlib
import os
import shutil
import tempfile
import weakref
from pathlib import Path

from lerobot_dcrl.envs.maze.generator import LAYOUTS_FILE, SIZE, Maze, mazes
from lerobot_dcrl.extras import require

BUILDER_VERSION = 1
WALL_TEXTURE = "STARTAN2"
PLAYER_START = 1  # Doom thing type
WALL_HEIGHT = 128


def cache_dir() -> Path:
    return Path(os.environ.get("DCRL_CACHE_DIR", Path.home() / ".cache" / "lerobot_dcrl"))


def _map_editor(maze: Maze):
    mapedit = require("omg.mapedit", "building the maze WAD")
    Linedef, Sector, Sidedef, Thing = mapedit.Linedef, mapedit.Sector, mapedit.Sidedef, mapedit.Thing  # noqa: N806
    editor = mapedit.MapEditor()
    sector = Sector(z_floor=0, z_ceil=WALL_HEIGHT, tx_floor="FLAT1", tx_ceil="CEIL1_1", light=255)
    editor.draw_sector([(0, 0), (0, SIZE), (SIZE, SIZE), (SIZE, 0)], sector, Sidedef(tx_mid=WALL_TEXTURE))
    for x1, y1, x2, y2 in maze.wall_segments()[4:]:
        first = len(editor.vertexes)
        editor.vertexes += [_vertex(x1, y1), _vertex(x2, y2)]
        editor.sidedefs += [Sidedef(tx_mid=WALL_TEXTURE, sector=0), Sidedef(tx_mid=WALL_TEXTURE, sector=0)]
        sides = len(editor.sidedefs)
        editor.linedefs.append(
            Linedef(
                vx_a=first, vx_b=first + 1, front=sides - 2, back=sides - 1, impassable=True, two_sided=True
            )
        )
    editor.things.append(
        Thing(x=SIZE // 8, y=SIZE // 8, angle=0, type=PLAYER_START, easy=1, medium=1, hard=1)
    )
    return editor


def _vertex(x: float, y: float):
    return require("omg.mapedit", "building the maze WAD").Vertex(int(x), int(y))


def wad_path() -> Path:
    digest = hashlib.sha256(LAYOUTS_FILE.read_bytes() + f"builder {BUILDER_VERSION}".encode()).hexdigest()[
        :16
    ]
    return cache_dir() / f"dcrl_mazes_{digest}.wad"


def build_wad() -> Path:
    """The WAD of all 60 mazes, built (atomically) if it is not in the cache yet."""
    path = wad_path()
    if path.is_file():
        return path
    wad = require("omg", "building the maze WAD").WAD()
    for name, maze in mazes().items():
        wad.maps[name] = _map_editor(maze).to_lumps()
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".wad.tmp", delete=False) as tmp:
        temporary = Path(tmp.name)
    wad.to_file(str(temporary))
    temporary.replace(path)
    return path


def doom_config(owner: object) -> Path:
    """A config file for one engine, seeded (paths outside the working directory) in a private temporary folder.

    The folder is removed when ``owner`` (the engine's game) is garbage-collected or the process exits.
    """
    folder = Path(tempfile.mkdtemp(prefix="dcrl-vizdoom-"))
    weakref.finalize(owner, shutil.rmtree, folder, ignore_errors=True)
    autoexec = folder / "autoexec.cfg"
    sections = ["[IWADSearch.Directories]", f"Path={folder}", "[FileSearch.Directories]", f"Path={folder}"]
    for game in ("Doom", "Heretic", "Hexen", "Strife", "Chex"):
        sections += [f"[{game}.AutoExec]", f"Path={autoexec}"]
    path = folder / "_vizdoom.ini"
    path.write_text("\n".join(sections) + "\n")
    return path
