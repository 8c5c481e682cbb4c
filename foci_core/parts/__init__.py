"""What a part is: the protocol of each kind of part (`interfaces`), the typed configuration bases
(`config`), the guard on privileged simulator state (`privileged`), and the recipe's grounding applied to
what a policy sees (`grounding`)."""
