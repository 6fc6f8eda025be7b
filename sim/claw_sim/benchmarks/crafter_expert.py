"""Crafter (crafter 1.8.3) with a scripted wood-collecting expert that reads the semantic map.

The paper's Crafter expert is a PPO agent trained with Achievement Distillation, which a 2-core
machine cannot train. `WoodExpert` stands in for it. Every step it reads Crafter's semantic map
(`env._sem_view()`: one material or object id per world cell) and the player's position, facing
and inventory, and then:

1. **Survival first**: it fights a zombie standing next to it (turns to it, `do`); a diagonal
   zombie, which can hit the player but cannot be hit, it waits for. Once it holds 3 wood it
   places a table and makes a wood sword there (zombies then die in 3 hits instead of 5). It
   sleeps when energy is at most 2 and no zombie is within 8 cells (until it wakes), walks to
   water and drinks when drink is at most 3, and hunts the nearest cow when food is at most 3.
2. **Otherwise it goes for wood**: a breadth-first search over walkable, unoccupied cells (grass,
   sand, path) finds the nearest cell next to a tree; it walks there (following that path while it
   stays free), turns to the tree (a move into a non-walkable cell only turns the player) and
   presses `do`. In crafter 1.8.3 a tree gives one wood and turns into grass, so it then walks
   to the next tree.
3. **Nothing reachable**: it explores, walking in one random direction for 4-10 steps.
4. **Imperfection**: with probability `epsilon` (0.05) a step is a uniformly random action
   instead, so the video also shows the other actions and their effects.

`--task=greedy_wood` plays the whole episode (the paper's Greedy Wood Collection: as much wood
as possible); `--task=single_wood` ends the episode on the step its first wood is collected (Single
Wood Collection). Wood counts are Crafter's `achievements['collect_wood']` (each collected unit;
the inventory itself caps at 9). Everything is seeded by the episode seed (world and expert).
"""

from collections import deque

import numpy as np

ACTIONS = [
    "noop", "move_left", "move_right", "move_up", "move_down", "do", "sleep", "place_stone",
    "place_table", "place_furnace", "place_plant", "make_wood_pickaxe", "make_stone_pickaxe",
    "make_iron_pickaxe", "make_wood_sword", "make_stone_sword", "make_iron_sword",
]  # crafter.constants.actions, in order (checked at construction)
MOVES = {(-1, 0): 1, (1, 0): 2, (0, -1): 3, (0, 1): 4}  # direction -> action index
NOOP, DO, SLEEP, PLACE_TABLE, MAKE_WOOD_SWORD = 0, 5, 6, 8, 14
TASKS = ("greedy_wood", "single_wood")
TASK_TEXT = {"greedy_wood": "collect as much wood as possible", "single_wood": "collect one wood"}


class WoodExpert:
    """Scripted Crafter player (see the module docstring). `act(env)` returns an action index."""

    def __init__(self, env, seed: int, epsilon: float = 0.05):
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.epsilon = epsilon
        world = env._world
        self._walkable = np.zeros(len(world._mat_ids) + 16, bool)
        for name in ("grass", "sand", "path"):
            self._walkable[world._mat_ids[name]] = True
        self._ids = dict(world._mat_ids)
        self._cow_id = env._sem_view._obj_ids[_crafter().objects.Cow]
        self._zombie_id = env._sem_view._obj_ids[_crafter().objects.Zombie]
        self._explore: tuple[tuple[int, int], int] | None = None
        self._path: list[tuple[int, int]] | None = None  # cells from our position to the target

    def act(self) -> int:
        player = self.env._player
        if player.sleeping:
            return NOOP
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(len(ACTIONS)))
        inv = player.inventory
        sem = self.env._sem_view()
        zombies = sem == self._zombie_id
        action = self._adjacent(zombies)
        if action is not None:  # a zombie next to us: fight it
            return action
        x, y = int(player.pos[0]), int(player.pos[1])
        if zombies[max(0, x - 1): x + 2, max(0, y - 1): y + 2].any():
            return NOOP  # a diagonal zombie (it can hit us, we cannot hit it): wait for it to step in front
        if inv["energy"] <= 2 and not zombies[max(0, x - 8): x + 9, max(0, y - 8): y + 9].any():
            return SLEEP  # only with no zombie within 8 cells: a sleeping player takes 7 damage a hit
        if inv["wood_sword"] == 0 and inv["wood"] >= 3:
            action = self._sword(sem)
            if action is not None:
                return action
        if inv["drink"] <= 3:
            action = self._go_and_do(sem, sem == self._ids["water"])
            if action is not None:
                return action
        if inv["food"] <= 3:
            action = self._go_and_do(sem, sem == self._cow_id)
            if action is not None:
                return action
        action = self._go_and_do(sem, sem == self._ids["tree"])
        return self._explore_step(sem) if action is None else action

    def _go_and_do(self, sem: np.ndarray, target: np.ndarray) -> int | None:
        """Next action towards the nearest cell next to a `target` cell (then turn to it and `do`).

        The breadth-first path is kept and followed while it stays valid (we are where it expects,
        its next cell is still free, its target still there), so the search runs about once per target.
        """
        action = self._adjacent(target)
        if action is not None:
            self._path = None
            return action
        pos = tuple(int(v) for v in self.env._player.pos)
        free = self._walkable[sem]
        path = self._path
        if path is not None and path[0] == pos and len(path) > 2 and target[path[-1]] and free[path[1]]:
            self._path = path[1:]
            return MOVES[(path[1][0] - pos[0], path[1][1] - pos[1])]
        self._path = None
        h, w = sem.shape
        parent = {pos: None}
        queue = deque([pos])
        while queue:
            cell = queue.popleft()
            for d in MOVES:
                x, y = cell[0] + d[0], cell[1] + d[1]
                if not (0 <= x < h and 0 <= y < w) or (x, y) in parent:
                    continue
                if target[x, y] and cell != pos:
                    path = [(x, y), cell]
                    while parent[path[-1]] is not None:
                        path.append(parent[path[-1]])
                    path.reverse()  # pos, ..., cell next to the target, target
                    self._path = path[1:]
                    return MOVES[(path[1][0] - pos[0], path[1][1] - pos[1])]
                if free[x, y]:
                    parent[(x, y)] = cell
                    queue.append((x, y))
        return None

    def _sword(self, sem: np.ndarray) -> int | None:
        """Place a table in front (2 wood) and make a wood sword at it (1 wood): zombies die in 3 hits, not 5."""
        player = self.env._player
        x, y = int(player.pos[0]), int(player.pos[1])
        near = sem[max(0, x - 1): x + 2, max(0, y - 1): y + 2]
        if (near == self._ids["table"]).any():
            return MAKE_WOOD_SWORD
        fx, fy = x + int(player.facing[0]), y + int(player.facing[1])
        h, w = sem.shape
        if 0 <= fx < h and 0 <= fy < w and self._walkable[sem[fx, fy]]:
            return PLACE_TABLE
        for d in MOVES:  # turn towards a free cell (that also moves there; fine)
            cx, cy = x + d[0], y + d[1]
            if 0 <= cx < h and 0 <= cy < w and self._walkable[sem[cx, cy]]:
                return MOVES[d]
        return None

    def _adjacent(self, target: np.ndarray) -> int | None:
        """`do` if facing a target cell, a turn towards one next to us, else None."""
        player = self.env._player
        pos = tuple(int(v) for v in player.pos)
        facing = tuple(int(v) for v in player.facing)
        h, w = target.shape
        for d in sorted(MOVES, key=lambda d: d != facing):
            x, y = pos[0] + d[0], pos[1] + d[1]
            if 0 <= x < h and 0 <= y < w and target[x, y]:
                return DO if d == facing else MOVES[d]
        return None

    def _explore_step(self, sem: np.ndarray) -> int:
        if self._explore is None or self._explore[1] <= 0:
            dirs = list(MOVES)
            self._explore = (dirs[int(self.rng.integers(4))], int(self.rng.integers(4, 11)))
        direction, left = self._explore
        self._explore = (direction, left - 1)
        return MOVES[direction]


def _crafter():
    import crafter

    return crafter


class CrafterRecorder:
    """`--env=crafter`: the scripted expert's play, 64 x 64 frames as the agent sees them, 10 fps."""

    fps = 10
    tasks = TASKS
    default_max_steps = 500
    action_feature = {"dtype": "int64", "shape": (1,), "names": ["crafter_action"]}
    action_meanings = ACTIONS

    def __init__(self, name: str = "crafter", task: str | None = None, render: str | None = None, epsilon: float = 0.05):
        self.name = name
        self.task = task or TASKS[0]
        if self.task not in TASKS:
            raise ValueError(f"--task={self.task!r} for crafter: choose one of {list(TASKS)}")
        if render not in (None, "default"):
            raise ValueError("--render is an ogbench_scene flag; crafter has one renderer")
        self.epsilon = epsilon
        crafter = _crafter()
        if list(crafter.constants.actions) != ACTIONS:
            raise RuntimeError(f"unexpected crafter action list {crafter.constants.actions}; this expert was written for crafter 1.8.3")

    @staticmethod
    def make_env(seed: int, max_steps: int):
        """The Crafter env the recorder plays (64 x 64 agent view); a fresh one per seed replays it
        exactly (`claw-plan` resets twice from the same seed)."""
        return _crafter().Env(area=(64, 64), view=(9, 9), size=(64, 64), reward=True, length=max_steps, seed=seed)

    def episode(self, seed: int, max_steps: int, on_frame) -> dict:
        """Plays one episode; `on_frame(image, action)` gets each observation and the action taken from it."""
        env = self.make_env(seed, max_steps)
        obs = env.reset()
        expert = WoodExpert(env, seed, self.epsilon)
        steps, wood, first_wood, ret = 0, 0, None, 0.0
        done = False
        while not done and steps < max_steps:
            action = expert.act()
            on_frame(obs, np.array([action], np.int64))
            obs, reward, done, info = env.step(action)
            steps += 1
            ret += reward
            wood = int(info["achievements"]["collect_wood"])
            if wood and first_wood is None:
                first_wood = steps
            if self.task == "single_wood" and wood:
                break
        return {
            "task": TASK_TEXT[self.task],
            "steps": steps,
            "wood": wood,
            "success": wood > 0,
            "first_wood_step": first_wood,
            "died": bool(env._player.health <= 0),
        }

    def close(self) -> None:
        pass
