"""The dispatcher service: pure decision core, Zenoh wiring, order journal."""
