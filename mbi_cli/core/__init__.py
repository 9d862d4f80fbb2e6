"""The bottom layer: the types every other part of mbi shares, with no I/O.

- :mod:`~mbi_cli.core.angles`: wrapping angles, differences on the circle;
- :mod:`~mbi_cli.core.plant`: the :class:`~mbi_cli.core.plant.Plant` protocol;
- :mod:`~mbi_cli.core.demo`: one demonstration (:class:`~mbi_cli.core.demo.Demo`);
- :mod:`~mbi_cli.core.episode`: one controlled episode's log and its step flags;
- :mod:`~mbi_cli.core.registry`: ``plant.type`` -> :class:`~mbi_cli.core.registry.PlantSpec`.

Nothing here imports a higher layer of mbi (``tests/test_layers.py`` holds the contract).
"""
