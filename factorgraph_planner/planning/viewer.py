"""An interactive 3D view of a plan in the browser, with viser (the [viz] extra).

The robot moves along the plan under a time slider (and a play button); the scene's
obstacles, the target, the hand path, the body spheres the optimizer prices (a toggle), the
closest link and obstacle at the shown step (the link drawn orange, the pair and distance
in the panel) and each obstacle's clearance over time (a plot, the exact meshes). Positions
in the robot's root frame (metres), which is viser's world frame here. `save` writes a
recording (`.viser`) that viser's static client replays, so a plan can be shared as a file.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from factorgraph_planner.extras import load
from factorgraph_planner.geometry.world import World
from factorgraph_planner.outputs import atomic_path
from factorgraph_planner.robot.kinematics import BatchedKinematics
from factorgraph_planner.robot.model import Robot
from factorgraph_planner.robot.spheres import BodySpheres
from factorgraph_planner.scene import BoxObstacle, CylinderObstacle, MeshObstacle, Scene, SphereObstacle
from factorgraph_planner.trajectory import Trajectory

VIEW_STEPS = 150  # the steps the slider moves through (evenly spread over the plan)
FULL_MESH_FACES = 60_000  # above this many triangles in all, links are drawn as their hulls
ROBOT_COLOUR, CLOSEST_COLOUR = (200, 200, 210), (255, 140, 0)


def _wxyz(R: np.ndarray) -> np.ndarray:
    """A rotation matrix as a unit quaternion (w, x, y, z)."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


class PlanViewer:
    """A viser server showing one plan (`Trajectory` of `robot` in `scene`); `world` (the
    exact geometry) gives the clearance plot and the closest pair, `spheres` the body
    spheres. A reactive run's times go on the slider as `marks` ((t, label), e.g. an event
    and its switch), and the obstacles its events add as `appearing` ((t, obstacle spec) or
    (t, obstacle spec, t removed)), shown from their time on (until their removal);
    `obstacle_positions(t)` gives where each moving obstacle is at time t (s): {name: root-frame
    centre (3,) m}, shown there at each step; `sampled_hands` (S, M, 3) m draws the hand paths
    of trajectories drawn from the plan's posterior. The server listens on `host`:`port` (0: a
    free port) until `close`."""

    def __init__(self, scene: Scene, robot: Robot, trajectory: Trajectory, world: World | None = None,
                 spheres: BodySpheres | None = None, host: str = "127.0.0.1", port: int = 0,
                 steps: int = VIEW_STEPS, marks: list[tuple[float, str]] | None = None,
                 appearing: list[tuple] | None = None,
                 sampled_hands: np.ndarray | None = None,
                 obstacle_positions: Callable[[float], dict[str, np.ndarray]] | None = None):
        viser = load("viz", "viser", "the interactive viewer")
        if port == 0:
            import socket

            with socket.socket() as s:  # a free port now; viser binds it next
                s.bind((host, 0))
                port = s.getsockname()[1]
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.scene, self.robot, self.trajectory, self.world = scene, robot, trajectory, world
        self.kinematics = world.kin if world is not None else BatchedKinematics(robot)
        n = len(trajectory.t)
        idx = np.unique(np.linspace(0, n - 1, min(steps, n)).round().astype(int))
        self.t, self.q = trajectory.t[idx], trajectory.q[idx]
        self.frames = self.kinematics.joint_frames(self.q)  # (R (S, nj, 3, 3), p (S, nj, 3))
        self.closest = [world.distance(q) for q in self.q] if world is not None and world.obstacles else None
        self._playing = threading.Event()
        self.marks, self.appearing = list(marks or []), []
        self._add_scene()
        self.sample_nodes = self._add_samples(sampled_hands)
        event_nodes = {}
        for t_add, obs, *until in appearing or []:
            node = self._add_obstacle(obs, f"/events/{obs.name}")
            if node is not None:
                self.appearing.append((float(t_add), float(until[0]) if until else np.inf, node))
                event_nodes[obs.name] = node
        # each step's moving obstacles: (node, root-frame centre); an added one's is its event's
        nodes = self.obstacle_nodes | event_nodes
        self.moving = None
        if obstacle_positions is not None:
            self.moving = [[(nodes[name], np.asarray(c, float))
                            for name, c in obstacle_positions(float(t)).items() if name in nodes]
                           for t in self.t]
        self._add_robot()
        self._add_spheres(spheres)
        self._add_panel()
        self.show_step(0)

    @property
    def port(self) -> int:
        """The port the server listens on (open http://host:port in a browser)."""
        return self.server.get_port()

    # --- the scene -----------------------------------------------------------------------
    def _add_scene(self) -> None:
        sc = self.server.scene
        sc.add_grid("/ground", width=2.0, height=2.0, cell_size=0.1, position=(0.0, 0.0, -0.001))
        self.obstacle_nodes = {}
        for obs in self.scene.obstacles:
            node = self._add_obstacle(obs, f"/obstacles/{obs.name}")
            if node is not None:
                self.obstacle_nodes[obs.name] = node
        target = np.asarray(self.scene.target.position, float)
        sc.add_icosphere("/target", radius=max(self.scene.target.tolerance, 0.01), color=(230, 30, 30),
                         position=target, opacity=0.6)
        hand = self.kinematics.frame_positions(self.trajectory.q, self.robot.end_effector)
        self.hand_path = hand
        segments = np.stack([hand[:-1], hand[1:]], axis=1)
        sc.add_line_segments("/hand_path", segments, colors=(40, 90, 220), thickness=0.004)

    def _add_samples(self, sampled_hands: np.ndarray | None) -> list:
        """The hand paths (S, M, 3) of trajectories drawn from the plan's posterior, thin and
        light under /posterior (`PlanResult.sample_hand_paths`); none without them."""
        if sampled_hands is None:
            return []
        nodes = []
        for k, path in enumerate(np.asarray(sampled_hands, float)):
            segments = np.stack([path[:-1], path[1:]], axis=1)
            nodes.append(self.server.scene.add_line_segments(f"/posterior/hand_{k}", segments,
                                                             colors=(140, 180, 240), thickness=0.0015))
        return nodes

    def _add_obstacle(self, obs, name: str, colour=(150, 110, 70)):
        """A scene obstacle as a viser node (None for a point cloud, whose points are not
        drawn here)."""
        sc = self.server.scene
        R = Rotation.from_euler("xyz", getattr(obs, "rpy", (0.0, 0.0, 0.0))).as_matrix()
        pose = {"wxyz": _wxyz(R), "position": np.asarray(obs.position, float)}
        if isinstance(obs, BoxObstacle):
            return sc.add_box(name, dimensions=tuple(obs.size), color=colour, **pose)
        if isinstance(obs, SphereObstacle):
            return sc.add_icosphere(name, radius=obs.radius, color=colour, **pose)
        if isinstance(obs, CylinderObstacle):
            return sc.add_cylinder(name, radius=obs.radius, height=obs.length, color=colour, **pose)
        if isinstance(obs, MeshObstacle):
            import trimesh

            mesh = trimesh.load(obs.file, force="mesh")
            mesh.apply_scale(obs.scale)
            return sc.add_mesh_simple(name, np.asarray(mesh.vertices), np.asarray(mesh.faces), color=colour,
                                      **pose)
        return None

    def _add_robot(self) -> None:
        links = self.robot.links
        self.hulls = sum(len(lk.faces) for lk in links) > FULL_MESH_FACES
        sc = self.server.scene
        self.link_frames, self.link_meshes = [], []
        for lk in links:
            frame = sc.add_frame(f"/robot/{lk.name}", show_axes=False)
            V, F = (lk.hull_vertices, lk.hull_faces) if self.hulls else (lk.vertices, lk.faces)
            mesh = sc.add_mesh_simple(f"/robot/{lk.name}/mesh", np.asarray(V, np.float32),
                                      np.asarray(F, np.uint32), color=ROBOT_COLOUR)
            self.link_frames.append(frame)
            self.link_meshes.append(mesh)
        self._link_names = [lk.name for lk in links]

    def _add_spheres(self, spheres: BodySpheres | None) -> None:
        self.spheres, self.sphere_nodes = spheres, None
        if spheres is None:
            return
        import trimesh

        ball = trimesh.creation.icosphere(subdivisions=1)
        self._ball = (np.asarray(ball.vertices, np.float32), np.asarray(ball.faces, np.uint32))

    def _sphere_centres(self, k: int) -> np.ndarray:
        sp = self.spheres
        return self.kinematics.point_positions(self.q[k:k + 1], sp.joint_ids, sp.centres)[0]

    def _add_panel(self) -> None:
        gui = self.server.gui
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        marks = tuple((round(float(t), 3), label) for t, label in self.marks) or None
        self.slider = gui.add_slider("t (s)", min=0.0, max=float(self.t[-1]), step=dt, initial_value=0.0,
                                     marks=marks)
        self.slider.on_update(lambda _: self.show_time(self.slider.value))
        play = gui.add_button("play / pause")
        play.on_click(lambda _: self._toggle_play())
        self.sphere_toggle = gui.add_checkbox("body spheres", initial_value=False,
                                              disabled=self.spheres is None)
        self.sphere_toggle.on_update(lambda _: self.show_step(self.step))
        self.status = gui.add_markdown("")
        note = "links drawn as their convex hulls" if self.hulls else "links drawn as their collision meshes"
        steps = len(self.trajectory.t)
        gui.add_markdown(f"**{self.scene.name}**: {steps} steps over {self.t[-1]:.2f} s; {note}")
        if self.world is not None and self.world.obstacles:
            distances, _ = self.world.clearance_profile(self.q)
            from viser import uplot

            series = (uplot.Series(label="t (s)"),) + tuple(
                uplot.Series(label=o.name, stroke=c, width=2)
                for o, c in zip(self.world.obstacles, ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"))
            )
            self.clearance = distances
            gui.add_uplot((self.t, *(100 * distances.T)), series, title="clearance (cm) per obstacle",
                          aspect=1.6)

    # --- showing a step ------------------------------------------------------------------
    def show_time(self, t: float) -> None:
        """Show the step nearest `t` seconds."""
        self.show_step(int(np.argmin(np.abs(self.t - t))))

    def show_step(self, k: int) -> None:
        """Put the robot (and the body spheres, the closest-pair highlight) at step k."""
        self.step = k
        R, p = self.frames[0][k], self.frames[1][k]
        with self.server.atomic():
            for lk, frame in zip(self.robot.links, self.link_frames):
                frame.wxyz = _wxyz(R[lk.joint_id])
                frame.position = p[lk.joint_id]
            text = f"step {k + 1} / {len(self.t)}, t = {self.t[k]:.2f} s"
            if self.closest is not None:
                d, link, obstacle = self.closest[k]
                for name, mesh in zip(self._link_names, self.link_meshes):
                    mesh.color = CLOSEST_COLOUR if name == link else ROBOT_COLOUR
                text += f"; closest: {link} to {obstacle}, {100 * d:.2f} cm"
            for t_add, t_gone, node in self.appearing:
                node.visible = bool(t_add <= self.t[k] < t_gone)
            for node, centre in self.moving[k] if self.moving is not None else ():
                node.position = centre
            passed = [label for t_mark, label in self.marks if t_mark <= self.t[k] + 1e-9]
            if passed:
                text += f"; last: {passed[-1]}"
            self.status.content = text
            if self.spheres is not None:
                show = bool(self.sphere_toggle.value)
                if show:
                    centres = self._sphere_centres(k)
                    if self.sphere_nodes is None:
                        upright = np.tile([1.0, 0.0, 0.0, 0.0], (len(centres), 1))
                        self.sphere_nodes = self.server.scene.add_batched_meshes_simple(
                            "/body_spheres", *self._ball, upright, centres, batched_scales=self.spheres.radii,
                            opacity=0.35, batched_colors=(90, 200, 255))
                    else:
                        self.sphere_nodes.batched_positions = centres
                if self.sphere_nodes is not None:
                    self.sphere_nodes.visible = show

    def _toggle_play(self) -> None:
        if self._playing.is_set():
            self._playing.clear()
            return
        self._playing.set()

        def run():
            dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.1
            k = self.step
            while self._playing.is_set():
                k = (k + 1) % len(self.t)
                self.slider.value = float(self.t[k])  # moves the robot through on_update
                time.sleep(dt)

        threading.Thread(target=run, daemon=True).start()

    # --- sharing -------------------------------------------------------------------------
    def save(self, path: Path, speed: float = 1.0) -> Path:
        """Write a recording of the plan played once at `speed` (a `.viser` file for viser's
        static client); the view is back at the first step after."""
        serializer = self.server.get_scene_serializer()
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.1
        for k in range(len(self.t)):
            self.show_step(k)
            serializer.insert_sleep(dt / speed)
        data = serializer.serialize()
        self.show_step(0)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(data)
        return path

    def close(self) -> None:
        """Stop playing and stop the server."""
        self._playing.clear()
        self.server.stop()

    def __enter__(self) -> PlanViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
