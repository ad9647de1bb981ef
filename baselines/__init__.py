"""Classical reference policies for shapeball tasks."""
