"""The RL stage's training envs: parallel worker processes, each running episodes of many training tasks.

Sub-env ``i`` of ``n`` owns the training tasks ``i, i + n, i + 2n, ...`` (every task belongs to some sub-env;
with more sub-envs than tasks, tasks repeat) and draws one of them uniformly at every reset, from its seeded
RNG; its task envs are built on first use and kept. Every sub-env freezes after its episode ends (LeRobot's
``FreezeAfterEpisodeEnd``): a rollout round runs one episode per sub-env, all started together, so that the
policy's batched demonstration encoding and history cache (the ones evaluation uses) serve the whole round.
The training envs carry no demonstrations: the trainer draws each episode's collection from the same bank it
checks, in the main process, instead of shipping (5, 500, 43) arrays from every worker at every step.

Several sub-envs per worker process (``WorkerGroupVectorEnv``): the policy's per-step cost is mostly fixed
overhead, so acting for 8-16 episodes in one batched call costs little more than for 2; each worker steps its
consecutive share of the sub-envs one after the other. Sub-env ``i`` is the same env with the same seeds
however the sub-envs are spread over processes, so the episodes do not depend on ``n_workers``.
"""

import contextlib
import multiprocessing
import traceback
from collections.abc import Callable
from functools import partial
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space


class MultiTaskEnv(gym.Env):
    """Episodes of a task drawn uniformly from ``tasks`` at each reset; ``info["task"]`` names it."""

    def __init__(self, tasks: list[str], make_env: Callable[..., gym.Env]):
        super().__init__()
        if not tasks:
            raise ValueError("a multi-task env needs at least one task")
        self.tasks = list(tasks)
        self._make_env = make_env
        self._envs: dict[int, gym.Env] = {}
        self.task_index = 0
        first = self._env(0)
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self.metadata = first.metadata
        self._max_episode_steps = first.unwrapped._max_episode_steps

    def _env(self, index: int) -> gym.Env:
        if index not in self._envs:
            self._envs[index] = self._make_env(task=self.tasks[index])
        return self._envs[index]

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.task_index = int(self.np_random.integers(len(self.tasks)))
        task_seed = int(self.np_random.integers(2**31 - 1))
        observation, info = self._env(self.task_index).reset(seed=task_seed, options=options)
        return observation, {**info, "task": self.tasks[self.task_index]}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self._env(self.task_index).step(action)
        return observation, reward, terminated, truncated, {**info, "task": self.tasks[self.task_index]}

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


def tasks_of_sub_env(tasks: list[str], index: int, n_envs: int) -> list[str]:
    """The training tasks sub-env ``index`` of ``n_envs`` draws from."""
    return [tasks[i % len(tasks)] for i in range(index, max(n_envs, len(tasks)), n_envs)]


def make_training_envs(
    tasks: list[str],
    make_env: Callable[..., gym.Env],
    n_envs: int,
    use_async: bool = True,
    n_workers: int | None = None,
) -> gym.vector.VectorEnv:
    """``n_envs`` multi-task sub-envs, spread over ``n_workers`` processes (forkserver; None: one per sub-env),
    or all in this process if ``use_async`` is False."""
    from lerobot_dcrl.envs.freeze import freeze_after_episode_end

    factories = [
        freeze_after_episode_end(partial(MultiTaskEnv, tasks_of_sub_env(tasks, i, n_envs), make_env))
        for i in range(n_envs)
    ]
    n_workers = n_envs if n_workers is None else n_workers
    if not 1 <= n_workers <= n_envs:
        raise ValueError(f"n_workers must be between 1 and n_envs={n_envs}, got {n_workers}")
    if use_async and n_workers > 1:
        return WorkerGroupVectorEnv(factories, n_workers)
    return gym.vector.SyncVectorEnv(factories, autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)


def _worker(pipe, factories: bytes) -> None:
    """A worker process: its sub-envs as a SyncVectorEnv, driven by (command, payload) messages. It is armed to
    die with the forkserver (which dies with the main process) before it unpickles its ``factories`` (they come
    cloudpickled: unpickling one imports its simulator) and builds its envs, seconds in which it does not read
    its pipe; after that, the pipe's end of file ends it too. It closes its envs as it goes (``close_with_parent``:
    a maze's VizDoom games are processes of their own)."""
    from lerobot_dcrl_forkserver import close_with_parent  # here: the main process must not arm itself

    close_with_parent()
    envs = None
    try:
        envs = gym.vector.SyncVectorEnv(
            cloudpickle.loads(factories), autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP
        )
        pipe.send(("ok", (envs.single_observation_space, envs.single_action_space, envs.metadata)))
        while True:
            command, payload = pipe.recv()
            if command == "reset":
                pipe.send(("ok", envs.reset(**payload)))
            elif command == "step":
                pipe.send(("ok", envs.step(payload)))
            elif command == "close":
                break
    except (KeyboardInterrupt, EOFError):
        pass
    except Exception:  # report to the main process, which raises it
        pipe.send(("error", traceback.format_exc()))
    finally:
        if envs is not None:
            envs.close()
        pipe.close()


def _concatenate(parts: list) -> Any:
    """Per-worker batches (arrays or dicts of them) -> one batch, in sub-env order."""
    if isinstance(parts[0], dict):
        return {key: _concatenate([p[key] for p in parts]) for key in parts[0]}
    return np.concatenate(parts)


def _merge_infos(infos: list[dict], sizes: list[int]) -> dict:
    """Vector-env info dicts (``key`` arrays with ``_key`` masks) of each worker -> one, in sub-env order; a key
    some workers lack gets their rows masked out."""
    merged = {}
    for key in dict.fromkeys(k for info in infos for k in info):
        if key.startswith("_"):
            continue
        template = next(info[key] for info in infos if key in info)
        if isinstance(template, dict):
            merged[key] = _merge_infos([info.get(key, {}) for info in infos], sizes)
            continue
        values = [
            info[key] if key in info else np.zeros(size, dtype=template.dtype)
            for info, size in zip(infos, sizes, strict=True)
        ]
        masks = [
            info.get(f"_{key}", np.zeros(size, bool)) if key in info else np.zeros(size, bool)
            for info, size in zip(infos, sizes, strict=True)
        ]
        merged[key], merged[f"_{key}"] = np.concatenate(values), np.concatenate(masks)
    return merged


class WorkerGroupVectorEnv(gym.vector.VectorEnv):
    """``len(factories)`` sub-envs in ``n_workers`` processes, each stepping its consecutive share of them
    (see the module docstring). Steps and resets are synchronous, like gymnasium's AsyncVectorEnv."""

    def __init__(self, factories: list[Callable[[], gym.Env]], n_workers: int):
        super().__init__()
        self.num_envs = len(factories)
        shares = np.array_split(np.arange(self.num_envs), n_workers)
        self.sizes = [len(share) for share in shares]
        context = multiprocessing.get_context("forkserver")
        # The forkserver arms itself to die with this process (lerobot_dcrl_forkserver, first), then imports this
        # module (torch, LeRobot, the plugin: ~7 s on 2 cores) once, and the workers fork from it. CPython 3.12's
        # default '__main__' preload never applies (the forkserver asks for the key 'main_path', which
        # get_preparation_data calls 'init_main_from_path'), so without this every worker imported all of it
        # again before it ran, in parallel, unable to notice that the main process was gone.
        context.set_forkserver_preload(["lerobot_dcrl_forkserver", __name__])
        self._pipes, self._processes = [], []
        for share in shares:
            parent, child = context.Pipe()
            process = context.Process(
                target=_worker, args=(child, cloudpickle.dumps([factories[i] for i in share])), daemon=True
            )
            process.start()
            child.close()
            self._pipes.append(parent)
            self._processes.append(process)
        spaces = self._receive()[0]
        self.single_observation_space, self.single_action_space, self.metadata = spaces
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def _receive(self) -> list:
        replies = [pipe.recv() for pipe in self._pipes]
        errors = [payload for status, payload in replies if status == "error"]
        if errors:
            self.close()
            raise RuntimeError(f"a training-env worker failed:\n{errors[0]}")
        return [payload for _, payload in replies]

    def reset(self, *, seed: list[int] | None = None, options: dict | None = None):
        seeds = [None] * self.num_envs if seed is None else list(seed)
        start = 0
        for pipe, size in zip(self._pipes, self.sizes, strict=True):
            pipe.send(("reset", {"seed": seeds[start : start + size], "options": options}))
            start += size
        observations, infos = zip(*self._receive(), strict=True)
        return _concatenate(list(observations)), _merge_infos(list(infos), self.sizes)

    def step(self, actions):
        start = 0
        for pipe, size in zip(self._pipes, self.sizes, strict=True):
            pipe.send(("step", actions[start : start + size]))
            start += size
        observations, rewards, terminated, truncated, infos = zip(*self._receive(), strict=True)
        return (
            _concatenate(list(observations)), np.concatenate(rewards), np.concatenate(terminated),
            np.concatenate(truncated), _merge_infos(list(infos), self.sizes),
        )  # fmt: skip

    def close_extras(self, **kwargs) -> None:
        for pipe, process in zip(self._pipes, self._processes, strict=True):
            if process.is_alive():
                with contextlib.suppress(BrokenPipeError, OSError):
                    pipe.send(("close", None))
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
            pipe.close()
        self._pipes, self._processes = [], []


def episode_tasks(info: dict, n_envs: int) -> list[str]:
    """Each sub-env's task, from a vector env's reset info."""
    return [str(task) for task in np.asarray(info["task"], dtype=object).reshape(n_envs)]
