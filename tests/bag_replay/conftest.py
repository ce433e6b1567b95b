def pytest_addoption(parser):
    parser.addoption("--regenerate", action="store_true", default=False,
                     help="write bags/<name>.expected.json from this run instead of comparing with it")
