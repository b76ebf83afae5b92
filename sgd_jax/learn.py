"""`python -m sgd_jax.learn ...`: the command line lives in `sgd_jax.cli.learn`."""

from sgd_jax.cli.learn import main

if __name__ == "__main__":
    raise SystemExit(main())
