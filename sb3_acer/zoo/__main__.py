"""``python -m sb3_acer.zoo {train,enjoy} [rl-zoo3 arguments]``: see :func:`sb3_acer.zoo.cli.main`."""

from sb3_acer.zoo.cli import main

if __name__ == "__main__":
    main()
