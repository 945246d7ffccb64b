; action costs: a constant cost and a cost from a static function
(define (domain roads)
  (:requirements :strips :typing :action-costs)
  (:types place - object truck)
  (:predicates (at ?t - truck ?p - place) (road ?a ?b - place) (visited ?p - place))
  (:functions (total-cost) - number (distance ?a ?b - place) - number)
  (:action drive
    :parameters (?t - truck ?a ?b - place)
    :precondition (and (at ?t ?a) (road ?a ?b))
    :effect (and (not (at ?t ?a)) (at ?t ?b) (visited ?b) (increase (total-cost) (distance ?a ?b))))
  (:action teleport
    :parameters (?t - truck ?a ?b - place)
    :precondition (at ?t ?a)
    :effect (and (not (at ?t ?a)) (at ?t ?b) (increase (total-cost) 100))))
