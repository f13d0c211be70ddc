"""Drivers: odv's control cycle in a loop with a robot and a wrist F/T sensor.

* :mod:`odv.driver.loop`: the loop (start at the current pose with the sensor tared, a
  deadline per period, the supervisor, a clean stop, every signal logged), for any robot
  and sensor with the small interfaces it defines;
* :mod:`odv.driver.sim`: odv's simulated plant as that robot and sensor (the default);
* :mod:`odv.driver.franka`: a Franka arm in torque mode over pylibfranka (``odv[franka]``);
* :mod:`odv.driver.netft`: the ATI Net F/T RDT client, and an emulator for tests;
* :mod:`odv.driver.mount`: the sensor's mounting and sign, to odv's ^E F_m;
* :mod:`odv.driver.franky_scene`: franky-sim's simulated FR3 with odv's object, sensor and
  operator, on loopback (``odv[franka-sim]``).

This package sits above odv.experiments (it runs scenarios); nothing below imports it.
"""
